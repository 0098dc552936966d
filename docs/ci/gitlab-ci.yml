# .gitlab-ci.yml — the same two gates on GitLab: conformance as a JUnit report (merge-request
# widget and pipeline "Tests" tab), counts to Bencher (BMF) with its own threshold alerts.
stages: [gate]

variables:
  CARGO_HOME: $CI_PROJECT_DIR/.cargo

.rust:
  image: rust:1.95-bookworm
  cache:
    key: cargo-$CI_COMMIT_REF_SLUG
    paths: [.cargo/registry, target]
  before_script:
    - apt-get update -qq
    - apt-get install -y -qq libopenblas-dev mesa-vulkan-drivers libvulkan1 pkg-config valgrind
    - cargo build -p qcreep

conformance:
  extends: .rust
  stage: gate
  script:
    - target/debug/qcreep conform --device all --dtype f32,f64 --json conformance.json --markdown conformance.md --junit conformance.xml
  artifacts:
    when: always
    reports:
      junit: conformance.xml
    paths: [conformance.json, conformance.md]

counts:
  extends: .rust
  stage: gate
  # The counted children need a mount namespace (docs/cli.md, bench count): a Docker executor
  # must run this job privileged (runner config `privileged = true`), or a shell executor as root.
  tags: [privileged]
  script:
    - target/debug/qcreep bench gate
    - curl --proto '=https' --tlsv1.2 -sSfL https://bencher.dev/download/install-cli.sh | sh
    - >
      bencher run --project qcreep --token "$BENCHER_API_TOKEN"
      --branch "$CI_COMMIT_REF_NAME" --testbed gitlab-privileged
      --adapter json --file counts-bencher.json --err
      "target/debug/qcreep bench count --json counts.json --tracker counts-bencher.json --tracker-format bencher"
  artifacts:
    when: always
    paths: [counts.json, counts-bencher.json]
