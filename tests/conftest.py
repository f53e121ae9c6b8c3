import sys
from pathlib import Path

from hypothesis import settings

# The oracle and case helpers sit beside the tests.
sys.path.insert(0, str(Path(__file__).parent))

# CI draws the same examples every run (tests stay deterministic); the long profiles explore.
settings.register_profile("ci", max_examples=200, deadline=None, print_blob=True, derandomize=True)
settings.register_profile("long", max_examples=5000, deadline=None, print_blob=True)
# The long fuzzing campaign of tests/test_fuzz.py.
settings.register_profile("fuzz", max_examples=100_000, deadline=None, print_blob=True)
settings.load_profile("ci")
