"""The motionGraph vocabulary, spelled once: schema type names, property names and the
names of what compose and analyze write. The schema's own names are those of
schemas/schema.usda (test_schema checks them against the registered plugin)."""

NS = "motionGraph:"  # the namespace of every motionGraph property

# Schema types
TEMPLATE_API = "MotionGraphTemplateAPI"
ARROW_TYPE = "MotionGraphForceArrow"
PATH_TYPE = "MotionGraphPath"
SCATTER_TYPE = "MotionGraphScatter"
SCENE_TYPE = "MotionGraphScene"
SCHEMA_TYPES = (TEMPLATE_API, ARROW_TYPE, PATH_TYPE, SCATTER_TYPE, SCENE_TYPE)

# Schema properties that the code reads or writes by name (read.py reads the rest as NS +
# their name)
FEATURE = NS + "feature"
FORCE = NS + "force"
RADIUS = NS + "radius"
CURVE = NS + "curve"

# What an output of compose holds
ROOT_PRIM = "/MotionGraph"
INSTANCES_SCOPE = "Instances"
SOURCE_FRAMES = NS + "sourceFrames"  # per instance and group, the template time code played

# What an analysis layer holds
VERTEX_GROUPS = NS + "vertexGroups"  # the GeomSubset family of a template's vertex groups
ANALYSIS_PREFIX = NS + "analysis:"
ANALYSIS_HASH = ANALYSIS_PREFIX + "hash"
DISPLAY_SET = "motionGraphDisplay"  # the variant set over a template that holds its analysis
DISPLAY_SHOWN, DISPLAY_HIDDEN = "groups", "none"  # its variants; DISPLAY_HIDDEN is selected
