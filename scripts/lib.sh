# Sourced by the scripts here (not run on its own).

# The executables of the CI test build (`cargo test --workspace --no-run`, which builds the
# psac binary too: no second feature set, so no second build of burn), one "NAME PATH" line
# each: `psac` (the binary, not its unit-test harness) and `kt-<test>` for every kernels-tests
# test binary.
build_executables() {
  cargo test --workspace --no-run --message-format=json 2>/dev/null | python3 -c '
import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") != "compiler-artifact" or not m.get("executable"):
        continue
    t = m["target"]
    if t["kind"] == ["bin"] and t["name"] == "psac" and not m["profile"]["test"]:
        print("psac", m["executable"])
    elif "kernels-tests" in m["package_id"] and t["kind"] == ["test"]:
        print("kt-" + t["name"], m["executable"])
'
}
