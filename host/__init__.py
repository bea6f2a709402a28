"""This machine as the processes of a run share it: loopback ports handed out once, the private
per-user temporary folder, the real-time scheduling class, and children that die with their
parent. Used by hw, link and console alike; imports only sim's exception tree.
"""
