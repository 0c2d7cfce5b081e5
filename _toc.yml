format: jb-book
root: book/intro
parts:
  - caption: Foundations
    chapters:
      - file: notebooks/01_pipelining
