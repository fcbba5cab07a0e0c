"""The step kinds of a study protocol, one module each; `registry.KINDS` lists them (app.study.steps.base
says what a kind is made of)."""
