import os

from hypothesis import HealthCheck, settings

# Derandomised so that CI and every developer see the same examples; FORMATIONLAB_HYPOTHESIS=explore
# turns the random search back on.
settings.register_profile("ci", derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("explore", deadline=None, max_examples=500)
settings.load_profile(os.environ.get("FORMATIONLAB_HYPOTHESIS", "ci"))
