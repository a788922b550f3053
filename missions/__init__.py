"""refswarm.missions"""

if (
    __name__ != "refswarm.missions"
):  # the folder is installed as refswarm.missions, never on its own
    raise ImportError(f"import refswarm.missions, not {__name__} (refswarm installs one package)")
