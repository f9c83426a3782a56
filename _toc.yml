# Table of contents. Chapters are the executed notebooks in book/notebooks/
# (generated from notebooks/NN_<section>.py by `python -m topicutils.execute`).
format: jb-book
root: book/intro
parts:
  - caption: The paper's sections
    chapters:
      - file: book/notebooks/01_data
