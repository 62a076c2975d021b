"""etl/synth"""
