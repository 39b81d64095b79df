"""Defaults shared by the API and the CLI, in one place so that they cannot drift apart. No
imports: the CLI reads them without loading Drake."""

N_SAMPLES = 100_000       # admissible samples per condition behind every `verified`
GATE_SAMPLES = 2_000       # samples per condition of the CLI's trust gate on a fresh result
                           # (the analysis sampled N_SAMPLES already; the gate re-checks
                           # every identity in the state's own units)
REGION_MAX_ITERS = 12     # bisection steps / alternation iterations of `verify_region`
