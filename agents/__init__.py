"""refswarm.agents"""

if __name__ != "refswarm.agents":  # the folder is installed as refswarm.agents, never on its own
    raise ImportError(f"import refswarm.agents, not {__name__} (refswarm installs one package)")
