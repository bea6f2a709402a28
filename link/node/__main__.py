"""``python -m link.node``: a node process (``link.node.process``)."""

from link.node.process import main

if __name__ == "__main__":
    main()
