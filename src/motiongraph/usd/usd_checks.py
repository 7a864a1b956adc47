"""OpenUSD's own validators (pxr.UsdValidation, what `usdchecker` runs) on a stage.

Their findings are reported beside motiongraph's own; they do not decide whether the stage
composes (USD's rules are about interchange, e.g. a missing defaultPrim), so validate's
exit status does not depend on them. An older usd-core without UsdValidation reports that
it could not run them.
"""

from __future__ import annotations

from dataclasses import dataclass

from pxr import Usd

from motiongraph.usd.diagnostics import diagnostic_trap

try:
    from pxr import UsdValidation
except ImportError:  # usd-core before 24.11
    UsdValidation = None

# Validators for packages (.usdz) and asset encapsulation judge how a file is shipped, not
# what the stage says: not run on an input stage.
SKIPPED = ("usdUtilsValidators:UsdzPackageValidator", "usdUtilsValidators:RootPackageValidator")


@dataclass(frozen=True)
class UsdFinding:
    severity: str  # "error", "warning" or "info"
    validator: str
    site: str  # the prim, property or layer it is about
    message: str

    def __str__(self) -> str:
        where = f"{self.site}: " if self.site else ""
        return f"{where}{self.message} [{self.validator}, {self.severity}]"

    def as_dict(self) -> dict[str, str]:
        return {
            "severity": self.severity,
            "validator": self.validator,
            "site": self.site,
            "message": self.message,
        }


def available() -> bool:
    return UsdValidation is not None


def usd_findings(stage: Usd.Stage) -> list[UsdFinding]:
    """What USD's registered validators find on the stage, in a deterministic order."""
    if UsdValidation is None:
        return []
    registry = UsdValidation.ValidationRegistry()
    validators = [
        v for v in registry.GetOrLoadAllValidators() if v.GetMetadata().name not in SKIPPED
    ]
    # Validators report through their errors; whatever they post to Tf besides stays quiet.
    with diagnostic_trap() as trap:
        errors = UsdValidation.ValidationContext(validators).Validate(stage)
        trap.Clear()
    findings = [_finding(error) for error in errors]
    return sorted(findings, key=lambda f: (f.site, f.validator, f.message))


def _finding(error) -> UsdFinding:
    kind = error.GetType()
    severity = {
        UsdValidation.ValidationErrorType.Error: "error",
        UsdValidation.ValidationErrorType.Warn: "warning",
    }.get(kind, "info")
    validator = error.GetValidator()
    name = validator.GetMetadata().name if validator else str(error.GetName())
    return UsdFinding(severity, str(name), _site(error), error.GetMessage().strip())


def _site(error) -> str:
    for site in error.GetSites():
        if site.IsProperty():
            return str(site.GetProperty().GetPath())
        if site.IsPrim():
            return str(site.GetPrim().GetPath())
        if site.GetLayer():
            return site.GetLayer().identifier
    return ""
