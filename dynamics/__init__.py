"""refswarm.dynamics"""

if (
    __name__ != "refswarm.dynamics"
):  # the folder is installed as refswarm.dynamics, never on its own
    raise ImportError(f"import refswarm.dynamics, not {__name__} (refswarm installs one package)")
