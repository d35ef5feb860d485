"""Runs requests through the Python client generated from the served OpenAPI document and compares
every number with the same request sent as plain HTTP.

Usage: python scripts/client_test.py BASE_URL
The generated package `crusher_cycle_client` must be importable (scripts/client_test.sh puts it on
PYTHONPATH). Fails (exit 1) when a call does not parse into its model, a number or field differs,
or the bad request's problem is not the one plain HTTP gets.
"""

import json
import sys
from pathlib import Path

from checks import Checks, http

from crusher_cycle_client import Client
from crusher_cycle_client.api.analysis import cycle, size_reduction
from crusher_cycle_client.api.examples import paper_example
from crusher_cycle_client.models import CycleRequest, CycleResponse, Problem, SizeReductionRequest, SizeReductionResponse

ROOT = Path(__file__).resolve().parent.parent
check = Checks("client")


def leaves(value, path=""):
    """Every scalar of a JSON value by its path: the numbers (and flags, strings) to compare."""
    if isinstance(value, dict):
        for k, v in value.items():
            yield from leaves(v, f"{path}.{k}" if path else k)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from leaves(v, f"{path}[{i}]")
    else:
        yield path, value


def compare(label, generated, plain):
    got, want = dict(leaves(generated)), dict(leaves(plain))
    numbers = sum(isinstance(v, (int, float)) and not isinstance(v, bool) for v in want.values())
    check(numbers > 0, f"{label}: plain HTTP answer holds {numbers} numbers")
    missing = sorted(set(want) - set(got))[:5]
    extra = sorted(set(got) - set(want))[:5]
    check(not missing and not extra, f"{label}: same fields through the client (missing {missing}, extra {extra})")
    differ = [(k, got.get(k), v) for k, v in want.items() if k in got and got[k] != v][:5]
    check(not differ, f"{label}: every value equal through the client {differ}")


def main():
    base = sys.argv[1]
    client = Client(base_url=base, raise_on_unexpected_status=True, timeout=120.0)

    # The paper cycle: the example through the client's own example call, then /v1/cycle.
    example = paper_example.sync(client=client)
    check(isinstance(example, CycleRequest), f"paper example parses as CycleRequest ({type(example).__name__})")
    _, example_http = http(base, "GET", "/v1/examples/paper")
    response = cycle.sync(client=client, body=example)
    check(isinstance(response, CycleResponse), f"paper cycle parses as CycleResponse ({type(response).__name__})")
    status, answer = http(base, "POST", "/v1/cycle", example_http)
    check(status == 200, f"paper cycle over plain HTTP: {status}")
    if isinstance(response, CycleResponse):
        compare("paper cycle", response.to_dict(), answer)

    # A size reduction (data/crushing_example.json).
    crushing = json.loads((ROOT / "data" / "crushing_example.json").read_text())
    reduced = size_reduction.sync(client=client, body=SizeReductionRequest.from_dict(crushing))
    check(isinstance(reduced, SizeReductionResponse), f"size reduction parses ({type(reduced).__name__})")
    status, answer = http(base, "POST", "/v1/size-reduction", crushing)
    check(status == 200, f"size reduction over plain HTTP: {status}")
    if isinstance(reduced, SizeReductionResponse):
        compare("size reduction", reduced.to_dict(), answer)

    # A bad request: the problem parses, with the same status, detail and field.
    bad = json.loads(json.dumps(example_http))
    bad["design"]["mantle"]["mass"] = -1.0
    detailed = cycle.sync_detailed(client=client, body=CycleRequest.from_dict(bad))
    status, answer = http(base, "POST", "/v1/cycle", bad)
    check(detailed.status_code == status == 422, f"bad request: 422 both ways ({detailed.status_code}, {status})")
    check(isinstance(detailed.parsed, Problem), f"bad request parses as Problem ({type(detailed.parsed).__name__})")
    if isinstance(detailed.parsed, Problem):
        compare("bad request", detailed.parsed.to_dict(), answer)
        check(detailed.parsed.field == "design.mantle.mass", f"bad request names its field ({detailed.parsed.field})")

    return check.summary()


if __name__ == "__main__":
    sys.exit(main())
