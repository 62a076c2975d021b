"""evaluation/planning"""
