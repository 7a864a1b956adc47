"""The only code that imports pxr: reading stages into plain data and writing layers."""
