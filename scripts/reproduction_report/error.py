"""The one error of the report: an input it cannot be built from."""


class ReportError(ValueError):
    """An input the report cannot be built from (names the file and what is wrong)."""
