"""Fixtures for the simulator tests; the helpers live in simhelpers.py.

(Test modules import helpers from ``simhelpers``, not from ``conftest``: several test folders
have a conftest.py, and only the first one imported would be the module named ``conftest``.)
"""

from simhelpers import case1, case2  # noqa: F401  (fixtures)
