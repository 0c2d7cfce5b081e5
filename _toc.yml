# Table of contents (Jupyter Book 1.x, jb-book format). Prose pages live in book/,
# executable chapters in notebooks/.
format: jb-book
root: book/intro
parts:
  - caption: Foundations
    chapters:
      - file: notebooks/01_pipelining
      - file: notebooks/02_delay_regret
      - file: notebooks/03_markov_augmentation
  - caption: Architectures and experiments
    chapters:
      - file: notebooks/04_architectures
      - file: notebooks/05_training
      - file: notebooks/06_findings
      - file: notebooks/07_theory_and_learning
  - caption: Hardware
    chapters:
      - file: notebooks/08_speedup
  - caption: For readers and teachers
    chapters:
      - file: book/notation
      - file: book/exercises
      - file: book/course
  - caption: Reference
    chapters:
      - file: book/api
        sections:
          - file: book/api/timing
          - file: book/api/nets
          - file: book/api/dag
          - file: book/api/audit
          - file: book/api/envs
          - file: book/api/regret
          - file: book/api/agent
          - file: book/api/common
          - file: book/api/runs
          - file: book/api/plain
          - file: book/api/ppo
          - file: book/api/sac
          - file: book/api/sweep
          - file: book/api/results
          - file: book/api/compare
          - file: book/api/paper
          - file: book/api/provenance
          - file: book/api/checks
      - file: book/references
  - caption: Reproduction report
    chapters:
      - file: notebooks/report_training
      - file: notebooks/report_ablations
