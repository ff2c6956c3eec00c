"""The network (torch) and the numpy-only pieces it shares with the runtime.

Importing this package does not import torch: `codec` and `features` are numpy only;
`network`, `sparse` and `train` need torch.
"""
