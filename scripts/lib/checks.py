"""The pass/fail harness of the scripts/check_*.sh checks: each check is a function decorated with
``@checks.check("name")``; it runs at once, a failure is printed with its traceback and does not
stop the others; ``checks.finish("prefix")`` prints "prefix: N passed, N failed" and exits
non-zero if any failed."""

import sys
import traceback

_results = []


def check(name):
    """Run the decorated function now as the check ``name`` and record its outcome."""

    def wrap(fn):
        try:
            fn()
            _results.append((name, None))
            print(f"ok   {name}")
        except Exception as error:  # one failing check must not hide the others
            _results.append((name, error))
            print(f"FAIL {name}: {error!r}")
            traceback.print_exc()
        return fn

    return wrap


def finish(prefix):
    """Print the summary line and exit: status 1 if any check failed, else 0."""
    passed = sum(1 for _, error in _results if error is None)
    failed = len(_results) - passed
    print(f"{prefix}: {passed} passed, {failed} failed")
    sys.exit(1 if failed else 0)
