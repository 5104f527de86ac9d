"""Run every benchmark module (bench/bench_*.py), or the ones named: python -m bench density."""

import importlib
import pkgutil
import sys
import time

import bench


def main(argv: list[str]) -> None:
    modules = pkgutil.iter_modules(bench.__path__)
    names = sorted(m.name for m in modules if m.name.startswith("bench_"))
    wanted = [f"bench_{a}" if not a.startswith("bench_") else a for a in argv]
    for name in wanted or names:
        if name not in names:
            sys.exit(f"error: no benchmark {name!r}; have: {', '.join(names)}")
        print(f"== {name[len('bench_') :]} ==", flush=True)
        t0 = time.perf_counter()
        importlib.import_module(f"bench.{name}").main()
        print(f"   ({time.perf_counter() - t0:.1f} s)\n", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
