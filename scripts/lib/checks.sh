# Sourced by the scripts/check_*.sh checks: `check NAME STATUS` prints "ok: NAME" or "FAILED: NAME"
# for an exit status (0 = passed) and counts it; `finish_checks PREFIX` prints
# "PREFIX: N passed, N failed" and returns non-zero if any check failed.
passed=0
failed=0
check() {
    if [ "$2" -eq 0 ]; then
        echo "ok: $1"
        passed=$((passed + 1))
    else
        echo "FAILED: $1"
        failed=$((failed + 1))
    fi
}
finish_checks() {
    echo "$1: $passed passed, $failed failed"
    [ "$failed" -eq 0 ]
}
