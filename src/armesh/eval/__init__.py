"""Layer 4, evaluation: surface sampling (`surface`), COV / MMD / 1-NNA and FID / KID
(`metrics`), headless pictures (`render`), the HTML level-of-detail viewer (`viewer`)
and the `armesh evaluate` report (`report`).

Imports the layers below (geometry, tokens, data, model); never generate or above.
"""
