"""The ground floor: estimator parameters, input checks, optional imports, linear algebra.

Private to the package (every module may use them; nothing here is public API).
"""
