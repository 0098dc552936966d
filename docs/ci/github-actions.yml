# .github/workflows/qcreep.yml — gate a change on numerical conformance and on instruction counts,
# and publish both: the conformance results as JUnit (test report and annotations), the counts to
# github-action-benchmark's chart (customSmallerIsBetter) on the gh-pages branch.
name: qcreep
on: [push, pull_request]

env:
  CARGO_TERM_COLOR: always

jobs:
  conformance:
    runs-on: ubuntu-24.04
    steps:
      - uses: actions/checkout@v4
      - uses: dtolnay/rust-toolchain@1.95
      # wgpu runs on the CPU through Mesa's lavapipe: the runner has no GPU, and the gate fails
      # when a compiled-in device is absent.
      - run: sudo apt-get update && sudo apt-get install -y libopenblas-dev mesa-vulkan-drivers libvulkan1 pkg-config
      - run: cargo build -p qcreep
      - name: conformance gate (exit 1 when any check fails or a device is absent)
        run: target/debug/qcreep conform --device all --dtype f32,f64 --json conformance.json --markdown conformance.md --junit conformance.xml
      - uses: mikepenz/action-junit-report@v4
        if: always()
        with:
          report_paths: conformance.xml
          require_tests: true
      - run: cat conformance.md >> "$GITHUB_STEP_SUMMARY"
        if: always()
      - uses: actions/upload-artifact@v4
        if: always()
        with:
          name: conformance
          path: conformance.*

  counts:
    runs-on: ubuntu-24.04
    permissions:
      contents: write   # github-action-benchmark pushes the chart data to gh-pages
    steps:
      - uses: actions/checkout@v4
      - uses: dtolnay/rust-toolchain@1.95
      - run: sudo apt-get update && sudo apt-get install -y libopenblas-dev mesa-vulkan-drivers libvulkan1 pkg-config valgrind
      - run: cargo build -p qcreep
      # The counted children run in a mount namespace with a fixed CPU presentation
      # (docs/cli.md, bench count): that needs root, or unprivileged user namespaces, which
      # Ubuntu 24.04's AppArmor restricts, hence sudo. Exit 1: a workload beyond its threshold
      # over the committed history; exit 2: counts not comparable with it (another presentation).
      - name: counted gate against reports/perf/history.jsonl
        run: sudo target/debug/qcreep bench gate
      - name: counts for the tracker
        run: sudo target/debug/qcreep bench count --json counts.json --tracker counts-github.json --tracker-format github
      - uses: benchmark-action/github-action-benchmark@v1
        with:
          name: qcreep instruction counts
          tool: customSmallerIsBetter
          output-file-path: counts-github.json
          github-token: ${{ secrets.GITHUB_TOKEN }}
          auto-push: ${{ github.event_name == 'push' && github.ref == 'refs/heads/main' }}
          alert-threshold: "101%"
          comment-on-alert: true
          fail-on-alert: true
