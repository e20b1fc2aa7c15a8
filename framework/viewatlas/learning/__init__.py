"""The learning side: VIEWS, the ATLAS of neighbourhoods, the learner, the GT-model.

Nothing here knows a pose: the learner receives views (as codes), commands and compass
readings only. The layers contract in ``make test`` lets this package import
:mod:`viewatlas.core` only: never :mod:`viewatlas.world` or :mod:`viewatlas.truth`.
"""
