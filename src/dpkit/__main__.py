"""``python -m dpkit`` (and ``accelerate launch -m dpkit train ...``)."""

from dpkit.cli.main import main

if __name__ == "__main__":
    main()
