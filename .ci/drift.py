"""Which packages of this environment differ from the lock:
python .ci/drift.py requirements.lock requirements-tools.in

Run by `make test-latest` in an environment built from pyproject.toml's ranges alone, so it
lists what upstream released since the lock was made. Information only: the tests that follow
decide whether the drift breaks anything.
"""

from __future__ import annotations

import sys
from importlib import metadata

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name


def locked(path: str) -> dict[str, str]:
    """{canonical name: pinned version} of the lock's lines whose markers hold here."""
    pins = {}
    for line in open(path, encoding="utf-8"):
        line = line.split("#", 1)[0].strip()
        if not line or line.startswith("-"):
            continue
        req = Requirement(line)
        if req.marker is not None and not req.marker.evaluate():
            continue
        (spec,) = req.specifier
        pins[canonicalize_name(req.name)] = spec.version
    return pins


def tools(path: str | None) -> set[str]:
    """The names of the lock's tools (pip, setuptools, uv...): not graspexp's dependencies,
    so an environment built from pyproject.toml's ranges need not hold them."""
    if path is None:
        return set()
    names = set()
    for line in open(path, encoding="utf-8"):
        line = line.split("#", 1)[0].strip()
        if line:
            names.add(canonicalize_name(Requirement(line).name))
    return names


def main(path: str, tools_path: str | None = None) -> None:
    skip = tools(tools_path) | {"graspexp"}  # the project itself is not in its lock
    pins = {n: v for n, v in locked(path).items() if n not in skip}
    here = {canonicalize_name(d.metadata["Name"]): d.version for d in metadata.distributions()}
    here = {n: v for n, v in here.items() if n not in skip}
    rows = [(n, pins.get(n, "-"), v) for n, v in sorted(here.items()) if pins.get(n) != v]
    rows += [(n, v, "-") for n, v in sorted(pins.items()) if n not in here]
    if not rows:
        print(f"drift: every package matches {path}")
        return
    print(f"drift: {len(rows)} packages differ from {path} (locked -> newest allowed):")
    width = max(len(n) for n, _, _ in rows)
    for name, old, new in rows:
        print(f"  {name:<{width}}  {old} -> {new}")


if __name__ == "__main__":
    main(*(sys.argv[1:3] or ["requirements.lock", "requirements-tools.in"]))
