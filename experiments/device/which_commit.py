"""Which commit a record's code came from: the commits whose files under lepjax/ and robots/ have the
record's ``source_digest`` (``lepjax.io.source_digest``). A GPU machine's copy of the working tree
carries the session's first ``.git``, so its records name that commit, "-dirty" once later commits
changed files; the digest names the code itself.

    python experiments/device/which_commit.py experiments/results/paper/units/param_noise.2/record.json
Prints each record's git_commit, its digest and the matching commits (newest first), or "none".
"""
import argparse
import json
import subprocess
import sys
from pathlib import Path

from lepjax.io import SOURCE_DIRS, digest_of_blobs

REPO = Path(__file__).resolve().parents[2]


def git(*args, repo=REPO) -> str:
    return subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True, check=True).stdout


def commit_digest(commit: str, repo=REPO) -> str:
    """``source_digest`` of a commit's tree, from its blob ids (``git ls-tree``)."""
    entries = []
    for line in git("ls-tree", "-r", commit, "--", *SOURCE_DIRS, repo=repo).splitlines():
        meta, rel = line.split("\t", 1)
        entries.append((rel, meta.split()[2]))
    return digest_of_blobs(entries)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("records", nargs="+", help="record.json files (a unit's, a run's meta)")
    ap.add_argument("--commits", type=int, default=400, help="how many commits back from HEAD to search")
    ap.add_argument("--repo", type=Path, default=REPO, help="the git repository (default: this one)")
    args = ap.parse_args(argv)
    docs = {}
    for f in args.records:
        try:
            docs[f] = json.loads(Path(f).read_text())
        except (OSError, ValueError) as e:
            raise SystemExit(f"{f}: not a readable JSON record ({e}); give a unit's record.json")
    commits = git("rev-list", f"--max-count={args.commits}", "HEAD", repo=args.repo).split()
    by_digest = {}
    for c in commits:
        by_digest.setdefault(commit_digest(c, repo=args.repo), []).append(c)
    missing = 0
    for f, d in docs.items():
        digest = d.get("source_digest")
        hits = by_digest.get(digest, []) if digest else []
        missing += not hits
        why = "none (recorded before source_digest existed)" if not digest else "none in the last " \
            f"{len(commits)} commits (the code was not committed as it ran)"
        print(f"{f}: git_commit {d.get('git_commit')}, source_digest {digest}: "
              + (" ".join(h[:12] for h in hits) if hits else why))
    return 1 if missing else 0


if __name__ == "__main__":
    sys.exit(main())
