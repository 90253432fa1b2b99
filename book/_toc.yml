format: jb-book
root: intro
chapters:
  - file: executed/00_patient
