"""Closed-loop evaluation of the scorers on held-out logs (docs/method.md §6).

    metrics    (package) nuPlan's closed-loop score as pure functions of arrays
    planning   (package) proposals and the closed-loop simulator
    baselines  (package) ER (PDM-Closed's scorer) and NC (the neural critic)
    statistics bootstrap intervals over scenarios, paired differences, strictly-best shares
    runs       the simulator's configuration from params and the ablation variants
    scorers    the candidate scorers compared: SLN, crisp, ER, NC
    summary    the tables from the per-run records; metrics/eval.json, reports/eval_summary.json
    stage      `flora evaluate`: scenarios × scorers × modes, ablations → the summary's files
    report     `flora report`: reports/report.html and report.md

A docstring-only package face: import the modules themselves.
"""
