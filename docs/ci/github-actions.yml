# mergeproof as a safety gate in GitHub Actions.
#
# Copy this file to .github/workflows/mergeproof.yml.  On every push and pull request it
# installs mergeproof, restores the result cache, runs `mergeproof check` against the
# committed reports/verification.json (the baseline) and uploads reports/.
#
# The job fails (exit 1) when the check falls short, when an obligation proved in the
# baseline is no longer proved, or when a corpus verdict changed; it fails with exit 2
# (one line naming the file and the rule) when the baseline is not a verification report.
# After an intended change, commit the new reports/verification.json as the next baseline.
#
# The cache: mergeproof keys every unit (a shape's proof, a corner search, a replay) by the
# content it depends on, so any restored cache is safe to use -- an entry whose code,
# parameters, versions or scenario changed is simply never looked up.  The actions/cache
# key below only decides which snapshot is restored and saved: the newest one for the
# same controller source, else (restore-keys) the newest one at all.  Add your own
# controller's module to hashFiles, e.g. 'src/my_merger/**/*.py'.  Entries are unpickled:
# restore the cache only from this repository's own runs (actions/cache does).
name: mergeproof

on:
  push:
    branches: [main]
  pull_request:

permissions:
  contents: read

jobs:
  check:
    runs-on: ubuntu-latest
    # A cold full check takes about 20 minutes on 2 cores; a warm one well under a minute.
    timeout-minutes: 90
    steps:
      - name: Check out the repository
        uses: actions/checkout@v4

      - name: Set up Python 3.11
        uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          cache: pip

      - name: Install mergeproof (z3, SUMO and Hypothesis come as pinned wheels)
        run: |
          python -m pip install --upgrade pip
          python -m pip install .

      - name: Restore the result cache
        uses: actions/cache@v4
        with:
          path: .mergeproof-cache
          key: mergeproof-${{ runner.os }}-py3.11-${{ hashFiles('strategies/**/*.py', 'verify/**/*.py', 'scenarios/**/*.py', 'pyproject.toml') }}
          restore-keys: |
            mergeproof-${{ runner.os }}-py3.11-

      # For your own controller, name it and its corpus, and keep its reports where the
      # baseline is committed (its gate is relative: the baseline's known shortfalls pass):
      #   mergeproof check --controller my_merger.ctl:CONTROLLER --corpus corpus \
      #     --out reports --baseline reports/verification.json
      - name: Check against the baseline
        run: |
          if [ -f reports/verification.json ]; then
            mergeproof check --baseline reports/verification.json
          else
            echo "no reports/verification.json yet: checking without a baseline"
            mergeproof check
          fi

      - name: Upload the reports
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: mergeproof-reports
          path: reports/
          if-no-files-found: warn
