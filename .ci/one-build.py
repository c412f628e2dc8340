"""One build for run, test and pip: the README's run command (`cargo run --release
-- demo`) compiles burn, and neither its test command nor `pip install ./python`
compiles it again. Cargo builds a crate again, into another file, when the features
it is asked for differ (as they did once for the Python package).

    python3 .ci/one-build.py builds RUN.json TEST.json
        Reads the two builds' `--message-format=json` output, prints their
        compiler messages as cargo would, and fails when the second compiled a burn
        crate or built one into a file the first did not.
    python3 .ci/one-build.py messages BUILD.json...
        Prints the compiler messages of builds that failed.
    python3 .ci/one-build.py pip TARGET_DIR MARKER
        Fails when a burn crate's library under TARGET_DIR is newer than MARKER
        (touched before `pip install ./python`).
"""

import json
import pathlib
import sys


def artifacts(path):
    """The build's burn artifacts, {(package, target): (fresh, filenames)}, after
    printing its compiler messages."""
    found = {}
    for line in pathlib.Path(path).read_text().splitlines():
        if not line.startswith("{"):
            continue
        m = json.loads(line)
        if m.get("reason") == "compiler-message":
            print(m["message"].get("rendered", ""), end="", file=sys.stderr)
        if m.get("reason") != "compiler-artifact":
            continue
        name = m["target"]["name"]
        if not name.startswith("burn"):
            continue
        found[(m["package_id"], name)] = (m["fresh"], sorted(m["filenames"]))
    return found


def builds(run, test):
    first, second = artifacts(run), artifacts(test)
    if not first:
        return [f"{run}: the run command's build has no burn crate"]
    wrong = []
    for key, (fresh, files) in sorted(second.items()):
        built = first.get(key, (None, []))[1]
        if not fresh or files != built:
            wrong.append(f"the test build compiled {key[1]} again ({'into ' + ', '.join(files) if files != built else 'not fresh'})")
    return wrong


def messages(*paths):
    for p in paths:
        if pathlib.Path(p).exists():
            artifacts(p)
    return []


def pip(target, marker):
    since = pathlib.Path(marker).stat().st_mtime
    libs = [p for p in pathlib.Path(target).glob("**/deps/libburn*") if p.stat().st_mtime > since]
    return [f"pip install ./python compiled {p.name} again" for p in sorted(libs)]


def main():
    what, *args = sys.argv[1:]
    wrong = {"builds": builds, "messages": messages, "pip": pip}[what](*args)
    for w in wrong:
        print(f"one build: {w}", file=sys.stderr)
    if wrong:
        sys.exit(1)
    if what != "messages":
        print(f"one build: {what}: no burn crate compiled twice")


if __name__ == "__main__":
    main()
