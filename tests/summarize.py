"""Print one closing line over every test result in RESULTS: Unity (host, QEMU) and pytest."""

from __future__ import annotations

import json
import sys
import xml.etree.ElementTree as ET
from pathlib import Path


def main() -> int:
    results = Path(sys.argv[1] if len(sys.argv) > 1 else "build/test-results")
    passed = failed = skipped = 0
    for path in sorted(results.glob("unity-*.json")):
        counts = json.loads(path.read_text())
        passed += counts["passed"]
        failed += counts["failed"]
    for junit in sorted(results.glob("pytest*.xml")):  # pytest.xml, and pytest-*.xml of the C targets' runs
        for suite in ET.parse(junit).getroot().iter("testsuite"):
            tests = int(suite.get("tests", 0))
            bad = int(suite.get("failures", 0)) + int(suite.get("errors", 0))
            skip = int(suite.get("skipped", 0))
            passed += tests - bad - skip
            failed += bad
            skipped += skip
    print(f"total: {passed} passed, {failed} failed, {skipped} skipped")
    return 0 if failed == 0 and passed > 0 else 1


if __name__ == "__main__":
    sys.exit(main())
