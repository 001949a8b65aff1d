# Sourced by the scripts/check_*.sh checks: `ensure_figures_venv NAME` creates the Python venv of the
# figures and reports ($FIGURES_VENV, default .venv-figures, relative to the repository root) from
# scripts/requirements.txt when it is missing or was built from another requirements file, and sets
# VENV to it. NAME prefixes the installation message.
ensure_figures_venv() {
    VENV="${FIGURES_VENV:-.venv-figures}"
    local stamp="$VENV/.requirements.txt"
    if [ ! -x "$VENV/bin/python" ] || ! cmp -s scripts/requirements.txt "$stamp"; then
        echo "$1: installing $VENV from scripts/requirements.txt" >&2
        python3 -m venv "$VENV"
        "$VENV/bin/pip" install --quiet --disable-pip-version-check -r scripts/requirements.txt
        cp scripts/requirements.txt "$stamp"
    fi
}
