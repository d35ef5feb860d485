"""Shared by scripts/ui_test.py and scripts/client_test.py: named checks and plain-HTTP calls."""

import json
import urllib.error
import urllib.request


class Checks:
    """Prints each check as it runs; `summary()` gives the closing `NAME: N passed, M failed` line."""

    def __init__(self, name):
        self.name, self.passed, self.failed = name, [], []

    def __call__(self, ok, what):
        print(("ok   " if ok else "FAIL ") + what)
        (self.passed if ok else self.failed).append(what)

    def summary(self):
        print(f"{self.name}: {len(self.passed)} passed, {len(self.failed)} failed")
        return 1 if self.failed else 0


def http(base, method, path, body=None, timeout=300):
    """(status, parsed JSON body) of a plain request, problems included."""
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(base + path, data=data, method=method, headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, json.load(r)
    except urllib.error.HTTPError as e:
        return e.code, json.load(e)
