"""refswarm.comms"""

if __name__ != "refswarm.comms":  # the folder is installed as refswarm.comms, never on its own
    raise ImportError(f"import refswarm.comms, not {__name__} (refswarm installs one package)")
