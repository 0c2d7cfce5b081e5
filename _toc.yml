format: jb-book
root: book/intro
parts:
  - caption: Foundations
    chapters:
      - file: notebooks/01_pipelining
      - file: notebooks/02_delay_regret
      - file: notebooks/03_markov_augmentation
  - caption: Experiments
    chapters:
      - file: notebooks/04_experiments
  - caption: Hardware
    chapters:
      - file: notebooks/05_speedup
