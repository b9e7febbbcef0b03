"""Training throughput of the compiled SDQL loop: ``python benchmarks/bench_training.py [--quick]``.

The same measurement as ``sdql bench``; prints its JSON object.
"""

import argparse
import json

from sdql import bench

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    print(json.dumps(bench.run(quick=args.quick), indent=2))
