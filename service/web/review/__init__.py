"""The review page (`cellseq review`): an engineer judges a part's proposed orders in a browser.

An interface over `service.learning.feedback` (the pipeline stage): `session` holds the model and
the question, `drawing` draws an order on the part, `app` serves the page, `command` is the CLI
command. Nothing here is imported by `cellseq --help`: Flask loads with the command.
"""
