"""The wire and its guards: messages, sealing, the key space, certificates, run secrets, Zenoh
sessions and the one trust decision. Imports nothing else of ``link``.
"""
