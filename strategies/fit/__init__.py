"""Fitting the paper's models to logged sessions. One module (or package) per analysis:

- `strategies.fit.passive`: passive-task trials (`sim.passive_log.PassiveLog`): decision-model enumeration
  over the 2^n cue subsets (naive Bayes with a lapse rate, BIC) and λ of ProbGain, LogOdds and InfoFree by
  profile likelihood, per participant × pressure level; with response times, the two together (a package:
  its `__init__` says which module does what).
- `strategies.fit.money`: maximum-entropy IRL of the weights ω_B, ω_D, ω_J under money pressure.
- `strategies.fit.fog`: AdaptiveSwitch's and ForwardExplore's parameters by maximum likelihood under fog.
- `strategies.fit.lag`: observation-lag model tests (lag m+1 against m).
- `strategies.fit.flags`: `Flag(parameter, flag, reason)`, the rows of a fit's flags table (money, lag).

Modules take parsed logs (`sim.log.EpisodeLog`, `sim.passive_log.PassiveLog`) and return frozen results;
reading and writing files is `app.commands.fit.<analysis>`'s job.
"""
