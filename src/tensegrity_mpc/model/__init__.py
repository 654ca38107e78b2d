"""The contact-aware GNN dynamics model: contact features, graph, network, training."""
