"""The market's chain client: the MappingMarket app's calls and boxes (client), its ARC-28 events
(events), the hex-map NFT's ARC-19 metadata (metadata), content-addressed storage (content) and
the award rule in plain Python (award). Everything that talks to the market on chain goes through
here; the agents above decide what to say."""
