"""evaluation/baselines"""
