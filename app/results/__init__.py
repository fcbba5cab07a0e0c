"""A study's results for the experimenter: what its participants did (`app.results.study`) and the plots of it
(`app.results.plots`), which /admin shows live and offers as PNG, SVG and CSV (`app.web.results`)."""
