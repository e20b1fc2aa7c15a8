"""The learning side: VIEWS, the ATLAS of neighbourhoods, the learner, the GT-model.

Nothing here knows a pose: the learner receives views (as codes), commands and compass
readings only. An import contract in ``make test`` forbids this package to import
:mod:`viewatlas.sim`.
"""
