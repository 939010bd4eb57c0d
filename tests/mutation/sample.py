"""Keep a seeded sample of N pending mutants of a cosmic-ray session; mark the rest SKIPPED, as cr-filter-* do.

Usage: python mutation/sample.py SESSION.sqlite N [SEED]. cosmic-ray has no sampling of its own.
"""
import random
import sqlite3
import sys

path, n, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]) if len(sys.argv) > 3 else 0
db = sqlite3.connect(path)
# in source order (job ids are random uuids), so that a seed picks the same mutants at every init
pending = [r[0] for r in db.execute(
    "select job_id from mutation_specs where job_id not in (select job_id from work_results) "
    "order by start_pos_row, start_pos_col, operator_name, occurrence")]
keep = set(random.Random(seed).sample(pending, min(n, len(pending))))
db.executemany("insert into work_results (job_id, worker_outcome, output, test_outcome, diff) "
               "values (?, 'SKIPPED', 'not in the sample', NULL, '')", [(j,) for j in pending if j not in keep])
db.commit()
print(f"{path}: {len(keep)} of {len(pending)} pending mutants kept")
