# Sourced by the sweep drivers (scripts/long_sweep.sh, scripts/slurm/submit.sh).
# `optimised_build TARGET_DIR CARGO_BUILD_ARGS...` builds the release profile with whole-program
# optimisation (fat LTO, one codegen unit) into TARGET_DIR: 3–4 % less time per training update
# than the plain release build, with byte-identical results (docs/performance.md, "Whole-program
# optimisation"). Its build is several times slower, so the tests and the README's commands keep
# the plain release profile; a sweep, built once for days of training, uses this one. TARGET_DIR
# keeps these artifacts apart from the checkout's target/release, so neither build undoes the other.
optimised_build() {
    local dir=$1
    shift
    CARGO_TARGET_DIR="$dir" CARGO_PROFILE_RELEASE_LTO=fat CARGO_PROFILE_RELEASE_CODEGEN_UNITS=1 \
        cargo build --release "$@"
}

# `optimised_bench_build TARGET_DIR CARGO_BENCH_ARGS...`: the same optimisation for a `cargo bench`
# build (the bench profile inherits release's settings; both are set so that neither wins alone).
optimised_bench_build() {
    local dir=$1
    shift
    CARGO_TARGET_DIR="$dir" CARGO_PROFILE_RELEASE_LTO=fat CARGO_PROFILE_RELEASE_CODEGEN_UNITS=1 \
        CARGO_PROFILE_BENCH_LTO=fat CARGO_PROFILE_BENCH_CODEGEN_UNITS=1 cargo bench "$@"
}
