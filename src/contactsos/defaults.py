"""Defaults shared by the API and the CLI, in one place so that they cannot drift apart. No
imports: the CLI reads them without loading Drake."""

N_SAMPLES = 100_000       # admissible samples per condition behind every `verified`
REGION_MAX_ITERS = 12     # bisection steps / alternation iterations of `verify_region`
