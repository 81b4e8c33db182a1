"""Dependency audit of the lock files (`make audit`; .ci/run runs it before the tests).

    python .ci/audit.py requirements.lock requirements-dev.lock

1. pip-audit (pinned in the dev extra) reads each lock as it is (`--require-hashes --disable-pip`: no
   resolution, no install, nothing in the venv changes) and asks the package index's vulnerability
   data of each pinned release.
2. A pin that pip-audit could not look up (its per-release JSON endpoint does not answer through
   every mirror or proxy; the network of this project's machines is one) is looked up in the index's
   project JSON instead, whose `vulnerabilities` are those of the project's latest release: exact for
   a pin that is the latest release; a pin older than that is listed as NOT AUDITED (a warning, not a
   failure: a new upstream release must not fail CI by itself).
3. A finding whose id (or one of its aliases) is in .ci/audit-allowlist.txt is accepted and printed
   with its reason; any other finding fails (exit 1). Exit 2: nothing could be audited at all.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import urllib.error
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ALLOWLIST = ROOT / ".ci" / "audit-allowlist.txt"
PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;\\]+)")


def canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def pins(lock: Path) -> dict[str, str]:
    """`name -> version` of every `name==version` line of a lock."""
    out = {}
    for line in lock.read_text().splitlines():
        m = PIN.match(line)
        if m:
            out[canonical(m.group(1))] = m.group(2)
    return out


def allowlist() -> dict[str, str]:
    """Accepted finding ids -> reason (`ID  reason` per line, `#` comments)."""
    out = {}
    if ALLOWLIST.is_file():
        for line in ALLOWLIST.read_text().splitlines():
            line = line.strip()
            if line and not line.startswith("#"):
                vid, _, reason = line.partition(" ")
                out[vid.strip()] = reason.strip() or "(no reason given)"
    return out


def pip_audit(locks: list[Path]) -> dict[str, list[dict]]:
    """pip-audit's findings per audited package (`name -> [vuln]`); packages it skipped are absent."""
    cmd = [sys.executable, "-m", "pip_audit", "--progress-spinner", "off", "--format", "json",
           "--require-hashes", "--disable-pip"]
    for lock in locks:
        cmd += ["-r", str(lock)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    try:
        report = json.loads(proc.stdout)
    except json.JSONDecodeError:
        print(f"pip-audit gave no report (exit {proc.returncode}):\n{proc.stderr.strip()}", file=sys.stderr)
        return {}
    audited: dict[str, list[dict]] = {}
    for dep in report.get("dependencies", []):
        if "skip_reason" in dep:
            continue
        audited[canonical(dep["name"])] = [
            {"id": v["id"], "aliases": v.get("aliases", []), "fixed_in": v.get("fix_versions", []),
             "summary": (v.get("description") or "").strip().splitlines()[:1]} for v in dep.get("vulns", [])]
    return audited


def project_json(name: str) -> dict | None:
    from pip._internal.models.index import PyPI  # the index pip itself uses by default

    try:
        with urllib.request.urlopen(f"{PyPI.pypi_url}/{name}/json", timeout=30) as r:
            return json.load(r)
    except (urllib.error.URLError, TimeoutError, json.JSONDecodeError, OSError):
        return None


def fallback(name: str, version: str) -> tuple[str, list[dict]]:
    """('audited' | 'older than latest X' | 'unreachable', vulns) from the project JSON."""
    data = project_json(name)
    if data is None:
        return "index unreachable", []
    latest = data.get("info", {}).get("version")
    if latest != version:
        return f"pinned {version}, latest release {latest}: its vulnerabilities are not published here", []
    vulns = [{"id": v["id"], "aliases": v.get("aliases") or [], "fixed_in": v.get("fixed_in") or [],
              "summary": [(v.get("summary") or v.get("details") or "").strip().split("\n")[0]]}
             for v in data.get("vulnerabilities") or [] if not v.get("withdrawn")]
    return "audited", vulns


def main(argv: list[str]) -> int:
    locks = [Path(a) for a in argv] or [ROOT / "requirements.lock", ROOT / "requirements-dev.lock"]
    pinned: dict[str, str] = {}
    for lock in locks:
        pinned.update(pins(lock))
    accepted = allowlist()

    found = pip_audit(locks)
    by_pip_audit = len(found)
    rest = sorted(set(pinned) - set(found))
    not_audited: dict[str, str] = {}
    with ThreadPoolExecutor(8) as pool:
        for name, (state, vulns) in zip(rest, pool.map(lambda n: fallback(n, pinned[n]), rest), strict=True):
            if state == "audited":
                found[name] = vulns
            else:
                not_audited[name] = state
    if not found:
        print(f"audit: no package of {len(pinned)} could be audited (is the package index reachable?)",
              file=sys.stderr)
        return 2

    failing, allowed, seen = [], [], set()
    for name in sorted(found):
        for v in found[name]:
            ids = [v["id"], *v["aliases"]]
            hit = next((i for i in ids if i in accepted), None)
            fixed = ", ".join(v["fixed_in"]) or "-"
            row = f"{name} {pinned[name]}  {v['id']}  fixed in: {fixed}  {v['summary'][0] if v['summary'] else ''}"
            if hit:
                seen.add(hit)
                allowed.append(f"{row}\n    accepted ({hit}): {accepted[hit]}")
            else:
                failing.append(row)

    print(f"audit of {', '.join(str(lk.name) for lk in locks)}: {len(pinned)} pinned packages; "
          f"{by_pip_audit} audited by pip-audit, {len(found) - by_pip_audit} by the index's project JSON, "
          f"{len(not_audited)} not audited")
    for name, why in sorted(not_audited.items()):
        print(f"  NOT AUDITED {name}: {why}")
    for row in allowed:
        print(f"  accepted finding: {row}")
    for vid in sorted(set(accepted) - seen):
        print(f"  allow-list entry {vid} matched no finding (remove it?)")
    if failing:
        print(f"Found {len(failing)} known vulnerabilit{'y' if len(failing) == 1 else 'ies'}:")
        for row in failing:
            print(f"  {row}")
        print("Upgrade the pin in pyproject.toml and run `make lock`, or accept the finding in "
              ".ci/audit-allowlist.txt with a reason.")
        return 1
    print(f"No known vulnerabilities found ({len(allowed)} accepted in .ci/audit-allowlist.txt)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
