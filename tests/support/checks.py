"""Shared by the Python end-to-end tests: named checks collected, and a summary exit."""
import sys

failures = []
passed = 0


def check(name, cond, detail=""):
    """Records one named check; detail is printed when it fails."""
    global passed
    if cond:
        passed += 1
    else:
        failures.append(f"{name}: {detail}")


def finish():
    """Prints the failures and the counts; exits 1 if any check failed."""
    for f in failures:
        print("FAIL", f)
    print(f"{passed} passed, {len(failures)} failed")
    sys.exit(1 if failures else 0)
