"""Ground-station test fixtures (defined in gcs_helpers, importable by the tests too)."""

from gcs_helpers import make_stub, pilot  # noqa: F401
