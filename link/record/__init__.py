"""What a run writes about itself: run.json fields, the link and health summaries, the collection
of the nodes' table batches, progress observers.
"""
